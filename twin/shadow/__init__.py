"""Shadow mode: the twin run live beside a cell, fed by its stream (design.md §18).

``wire`` is the stream's format (the cell log's messages, one per datagram or line); ``feed``
listens for it and keeps the stream's health; ``tracker`` drives the twin's plant by the cell's
commands as they come and compares what its sensor would see with what the cell's saw;
``alarms`` says when the two part; ``fake_cell`` plays a log as a cell would; ``recording`` keeps
a shadow session as a cell log with its residuals and alarms; ``cli`` holds the commands.
"""
