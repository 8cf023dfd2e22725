"""slcli: cooperative transport of a slung load by several quadrotors (Levy & Idan report)."""

__version__ = "0.1.0"
