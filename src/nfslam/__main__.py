from nfslam.cli import main

# Guarded: Dask's worker processes (compare --workers) start by importing the parent's main module.
if __name__ == "__main__":
    main()
