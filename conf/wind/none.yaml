# Still air (the report): the drag of eq. 1/6 and eq. 8 acts on the ground speed.
_target_: slcli.scenario.wind.NoWind
