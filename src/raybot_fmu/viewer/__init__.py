"""The 3D viewer (viser, in the browser): replay of a results CSV, headless movies, live streaming of a run.

Needs the optional extra 'view' (pip install 'raybot_fmu[view]'); `raybot-fmu movie` also a Chromium browser.
"""
