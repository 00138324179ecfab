"""Reports: data files and figures written from plain result data."""
