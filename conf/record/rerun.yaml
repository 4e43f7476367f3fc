rerun: true
mode: file
rate: 500.0
connect_url: ""
