# No faults (issue 17; see README "Faults").
kind: none
