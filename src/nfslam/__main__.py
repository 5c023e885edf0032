from nfslam.cli import main

main()
