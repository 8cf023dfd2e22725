rate_hz: 100.0
scene_rate_hz: 10.0
mcap: true
figures: true
table: true
video: false  # true: slcli render writes video.mp4 at the end of the run (needs mcap)
