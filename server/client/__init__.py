"""``posetrack-submit``, the participant's client of the evaluation server (httpx + click).

``cli`` holds the group and the reading commands, ``submitting`` validate / submit / wait,
``context`` what the commands share, ``api`` the REST calls and their exit codes, ``config`` the
stored token, ``offline`` packing and the offline validation (the server's own checks),
``output`` what is printed. Nothing here touches a database or a queue; ``offline`` imports the
server's storage and validation modules only to run the very same checks an upload goes through."""
