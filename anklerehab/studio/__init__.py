"""``anklerehab studio``: the ankle-foot model, its attachments and its plans in the browser.

:mod:`~anklerehab.studio.session` holds the state and the numbers (no browser), :mod:`~anklerehab.studio.app`
the viser scene and GUI, :mod:`~anklerehab.studio.gate` the token check in front of viser,
:mod:`~anklerehab.studio.checks` an element's checks, :mod:`~anklerehab.studio.plan_view` the plan replay.
"""
