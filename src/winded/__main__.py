from winded.launcher import main

main()
