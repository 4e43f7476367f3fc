from pipelines.report import main

main()
