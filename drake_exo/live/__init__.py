"""A live co-manipulation session: ``drake-exo interact``.

The user, at a browser, is the human force source of Fig. 2 (``human_force.kind: live``):
Meshcat buttons with key codes, two sliders and a gamepad's stick (``controls``) command a
force that ``blocks.live_force.LiveHumanForce`` applies at the handle, while the closed loop
runs paced at a real-time rate and is drawn live (``view``, ``text``). On quit the session
writes a normal results folder plus the user's force as a CSV that replays it
(``session``). ``browser`` drives the real page in headless Chromium over the DevTools
protocol (the browser test and the README's screenshot).
"""
