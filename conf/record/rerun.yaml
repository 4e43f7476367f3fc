rerun: true
mode: file
rate: 200.0
connect_url: ""
