# Thin conda-forge environment for adcpkit. pyproject.toml is the source of truth for the
# dependencies; tests/test_packaging.py checks that this file names the same packages.
name: adcpkit
channels:
  - conda-forge
dependencies:
  - python>=3.11
  - numpy>=1.24
  - scipy>=1.10
  - pandas>=2.0
  - xarray>=2023.6
  - netcdf4>=1.6
  - matplotlib>=3.7
  - pyyaml>=6.0
  - tqdm>=4.60
  # notebook extra
  - jupyterlab>=4.0
  - ipywidgets>=8.0
  - papermill>=2.4
  - ipykernel>=6.0
  # test extra
  - pytest>=7.4
  - pytest-xdist>=3.5
  - nbval>=0.10
  - hypothesis>=6.80
  - ruff>=0.5
  - playwright>=1.40  # drives Debian's chromium (apt-get install chromium), not its own download
  # docs extra
  - sphinx>=7.2
  - myst-parser>=2.0
  - myst-nb>=1.0
  - numpydoc>=1.6
  - jupyter-server-mathjax>=0.2.6  # MathJax served from the docs build (the site reads offline)
  - pydata-sphinx-theme>=0.15
  - pip
  - pip: ["-e .[notebook,test,docs]"]
