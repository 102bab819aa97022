"""The calsim command-line app and the Rerun recording of runs."""
