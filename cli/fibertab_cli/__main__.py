from fibertab_cli.main import main

main()
