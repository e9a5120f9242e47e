"""From raw pings to ensembles: per-ping heading correction, ping editing and averaging, streamed.

Entry point: :func:`average_pings` (ENR files and their N1R/N2R or plain NMEA logs, or a UHDAS
cruise directory → a cruise Dataset of ensembles that :func:`adcpkit.calibrate` accepts
directly). Defaults: :data:`EDIT_DEFAULTS`. The method and where it differs from UHDAS are in
``docs/calibration.md`` ("The ping-level path"; its study in ``docs/validation.md``); the UHDAS input in ``docs/uhdas.md``: its
``.raw`` files and sensor logs stand in for ENR files and N1R/N2R logs
(:mod:`~adcpkit.stages.pings.uhdas`), with UTC from UHDAS's monotonic-clock fit.

Per ping
--------
1. **Time.** UTC = PC clock (the RTC field VmDas writes) − PC−UTC offset: from the navigation
   block where the file has one (``time_utc`` of :func:`adcpkit.io.read_pd0`), else from the
   ``$PADCP`` tag with the ping's ensemble number in the logs, else `pc_clock_offset`, else
   interpolated between known offsets, else the PC clock is taken as UTC (with a warning). A
   ``$PADCP`` tag whose N1R and N2R copies disagree is not used; a ping whose clock disagrees
   with its ensemble-number neighbours (:mod:`~adcpkit.stages.pings.clock`) is dropped and
   counted.
2. **Gyro heading**: the N2R ``HDT`` gyro interpolated (circularly, gaps ≤ 5 s) to the ping,
   else the heading of the variable leader (`gyro` chooses).
3. **Accurate heading**: the attitude samples of the logs after the heading stage's QC
   (:func:`adcpkit.stages.heading.heading_correction` defaults: Ashtech mrms ≤ 0.015 m, brms ≤ 0.2 m,
   no reacquisition; POS MV accuracy ≤ 0.02°, GAMS ok; exact zeros missing; running-median
   despike of ``dh = gyro − accurate`` over 301 samples at 1°) give ``dh`` per sample, which is
   interpolated linearly in time to the ping where the bracketing valid samples are at most
   `attitude_max_gap_s` apart. That is ``dh`` **per ping**.
4. **Beam → instrument → earth** with the file's beam angle, pattern, orientation, EA
   (`alignment`), the ping's pitch and roll and the gyro heading (:mod:`adcpkit.io.transform`);
   earth-coordinate files are taken as recorded (rotated by the acquisition system's heading).
5. **Editing** (:data:`EDIT_DEFAULTS`, each a keyword): bad values (any beam missing), low
   correlation, low percent good, error velocity, the side-lobe layer above the bottom from the
   ping's own BT range (``range·cos θ``), bins near the transducer, weak profiles (too few good
   bins in the reference layer), per ensemble the tests of files with echo intensity (UHDAS
   ``ampfilt``, the bottom found in the amplitude; optionally UHDAS's weak-profile test and the
   CODAS wire test: :mod:`~adcpkit.stages.pings.amplitude`) and a spike test of each bin's
   deviation from the ping's reference-layer mean against the ensemble median of that deviation
   (robust to the ship's own acceleration and turning within the ensemble). Bottom-track pings
   need four beams and a small BT error velocity.

Per ensemble (``ensemble_seconds``, boundaries at multiples of it since 00:00 UTC)
---------------------------------------------------------------------------------
``time`` is the last ping (CODAS: the end), ``time_start`` the previous ensemble's last ping
when contiguous (else the first ping minus one ping interval). ``u``, ``v`` are the mean of the
accepted pings; ``pg`` the percentage of pings accepted per bin; ``bt_u``, ``bt_v``, ``bt_depth``
the mean of the accepted BT pings (ship over ground, below the transducer). Positions at
``time`` and ``time_start`` are the N1R GGA fixes interpolated linearly (gaps ≤ `max_fix_gap_s`);
the fixes themselves go on ``fix_time``.

**No double heading correction, none lost.** The data model's ``u``, ``v`` are in the gyro frame
and ``calibrate`` rotates each ensemble by its ``dh`` from the heading stage. So the accurate
headings interpolated to the pings are kept as the attitude stream of the cruise (on
``attitude_time``: ``attitude_heading`` = gyro − dh, ``attitude_gyro_heading`` = gyro), the
heading stage is run on it (``heading_params``; the defaults of
:func:`adcpkit.stages.heading.heading_correction`) to get the per-ensemble ``dh_k`` with its gap
filling, and with ``heading="attitude"`` each ensemble is stored as
``u + i v = (e^{−i·dh_k}·Σ_valid e^{+i·dh_p}·U_p + Σ_rest U_p) / n``. ``calibrate`` computes the
same ``dh_k`` from the same stream and applies ``e^{+i·dh_k}``: the result is each ping rotated by
its own accurate heading where it had one, and by the heading stage's gap-filled ``dh_k`` where
not. ``ping_dh_reference`` records ``dh_k``; calling ``calibrate`` with other heading parameters
rotates by the difference only. ``heading="gyro"`` averages the gyro-rotated pings (the
ensemble-level correction of the existing chain, for comparison). ``heading_attitude_fraction``
is the fraction of pings with an accurate heading.

**Kept streams** (`stream_seconds`, 10 s): the attitude stream holds one sample per block of
`stream_seconds` of an ensemble (mean time, circular means of gyro and dh over the block's pings
with a dh, where at least half have one), ``fix_time`` the first fix of every `stream_seconds`;
both are a fixed multiple of the ensembles, not of the cruise's seconds. ``stream_seconds=0``
keeps one sample per ping and every fix.

Streaming, memory bounded by the chunk
--------------------------------------
A plan from each file's first and last 64 kB: the PC clock and ensemble numbers of every ENR
file, the UTC span and ``$PADCP`` range of every log. ENR files are read one at a time in clock
order (:func:`adcpkit.io.read_pd0`); for each, the logs holding its ``$PADCP`` tags and the logs
covering its pings (plus a pad for the fix, gyro and attitude interpolation) are read as compact
streams (:class:`~adcpkit.stages.pings.logs.LogWindow`) and dropped once the pings have passed
them. The attitude despike runs on each window, widened until the samples used have half a
despike window of samples on both sides (or the window reaches the cruise's ends): identical to
the despike of the whole stream (:func:`~adcpkit.stages.pings.attitude.despike_dh`). Within a
file pings are processed in batches of `chunk_pings`, and the pings of the last, incomplete
ensemble are carried into the next batch (across file boundaries). The per-ensemble results go
into buffers sized once from the plan. Memory is one file, one batch and one log window plus the
per-ensemble results, not the cruise. Pings at or before the last ping already processed
(duplicated across file boundaries) are dropped and counted; a time gap longer than
`gap_warn_s` between pings (a missing file) gives a
:class:`~adcpkit.exceptions.CruiseQualityWarning` naming it. A progress bar (tqdm) runs when
`progress` is True, or by default in a terminal or notebook.

Over dask workers (`workers`, `scheduler`, `n_chunks`): the files are split into runs of
consecutive files at ensemble boundaries; each task averages the pings of its UTC range (reading
the neighbouring files that may hold some) with the logs of that window, and the chunks' rows are
joined before the whole-cruise steps (start times and positions, the heading stage): the serial
result.

Modules
-------
- :mod:`~adcpkit.stages.pings.average`: :func:`average_pings`, the driver;
- :func:`raw_files` (from :mod:`adcpkit.io.inputs`): the raw files of a cruise;
- :mod:`~adcpkit.stages.pings.options`: the options of a run (:class:`~adcpkit.stages.pings.options.AverageOptions`);
- :mod:`~adcpkit.stages.pings.plan`: where each file and log lies in time; the chunks;
- :mod:`~adcpkit.stages.pings.chunk`: one chunk's pass over its files, batch by batch;
- :mod:`~adcpkit.stages.pings.reading`: one ENR file's pings as arrays;
- :mod:`~adcpkit.stages.pings.clock`: UTC of the pings from the PC clock;
- :mod:`~adcpkit.stages.pings.logs`: the logs read alongside the pings (:class:`~adcpkit.stages.pings.logs.LogWindow`);
- :mod:`~adcpkit.stages.pings.attitude`: gyro heading and dh per ping, the attitude despike;
- :mod:`~adcpkit.stages.pings.transform`: beam → earth with each ping's heading and tilts;
- :mod:`~adcpkit.stages.pings.editing`: the editing tests and thresholds (:data:`EDIT_DEFAULTS`);
- :mod:`~adcpkit.stages.pings.amplitude`: the tests that need an ensemble's pings (amplitude, bottom, wire);
- :mod:`~adcpkit.stages.pings.uhdas`: a UHDAS cruise directory as the plan's files and logs;
- :mod:`~adcpkit.stages.pings.batch`: a batch of pings processed (earth velocities, edit codes, BT);
- :mod:`~adcpkit.stages.pings.accumulate`: pings to per-ensemble sums, the spike test, kept streams;
- :mod:`~adcpkit.stages.pings.output`: the cruise Dataset from the chunks' rows;
- :mod:`~adcpkit.stages.pings.parallel`: the chunks on dask workers.
"""

from adcpkit.io.inputs import RAW_SAMPLE, raw_files
from adcpkit.stages.pings._helpers import PingAverageError
from adcpkit.stages.pings.attitude import despike_dh as despike_dh
from adcpkit.stages.pings.average import average_pings
from adcpkit.stages.pings.editing import EDIT_DEFAULTS, EDIT_TESTS, edit_defaults

__all__ = ["average_pings", "raw_files", "EDIT_DEFAULTS", "EDIT_TESTS", "PingAverageError",
           "edit_defaults", "RAW_SAMPLE"]
