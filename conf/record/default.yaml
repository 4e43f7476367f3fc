rerun: false
mode: file                   # file | live
rate: 500.0                  # recorded samples per second
connect_url: ""              # live mode: viewer address; empty spawns one
