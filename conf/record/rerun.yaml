rerun: true
mode: file
rate: 200.0
connect_url: ""
sweep_view: false            # a sweep's live view, sweep.rrd beside its table (record.mode=live: streamed too)
