# No faults (the kinds of fault: docs/how-to/faults.md).
kind: none
