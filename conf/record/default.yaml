rerun: false
mode: file                   # file | live
rate: 200.0                  # recorded samples per second (36 per vibration period)
connect_url: ""              # live mode: viewer address; empty spawns one
sweep_view: false            # a sweep's live view, sweep.rrd beside its table (record.mode=live: streamed too)
