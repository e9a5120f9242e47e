"""Decimal days: the CODAS convention (method notes §1, §10.3 item 5, pitfall 11)."""

import numpy as np
import pytest

from adcpkit.core.timeutil import dday_from_time, time_from_dday


@pytest.mark.parametrize(
    "dday, iso",
    [
        (284.556308, "1993-10-12T13:21:05"),  # [P10] Table 3, segment 1
        (312.196563, "1993-11-09T04:43:03"),  # [P10] Table 3, segment 4
        (0.5, "1993-01-01T12:00:00"),         # noon on 1 January is 0.5, not 1.5
        (365.25, "1994-01-01T06:00:00"),      # keeps counting past 365 (1993 is no leap year)
    ],
)
def test_dday_reference_values(dday, iso):
    t = time_from_dday(dday, 1993)
    assert str(t.astype("datetime64[s]")) == iso
    assert dday_from_time(np.datetime64(iso), 1993) == pytest.approx(dday, abs=1e-6)


def test_round_trip_is_exact_to_the_nanosecond():
    d = np.array([283.0, 284.556308, 313.999999, 400.123456789])
    back = dday_from_time(time_from_dday(d, 1993), 1993)
    np.testing.assert_allclose(back, d, rtol=0, atol=1e-9)


def test_leap_year_base():
    # 2024 is a leap year: 1 March is day-of-year 61, dday 60
    assert dday_from_time(np.datetime64("2024-03-01T00:00"), 2024) == 60.0


def test_bad_yearbase():
    with pytest.raises(ValueError, match="yearbase"):
        time_from_dday(1.0, 1993.5)
