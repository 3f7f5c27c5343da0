"""geometry: bone meshes, the default anatomy read from the installed myo-sim package, user meshes,
mirroring to a left foot, and the attachment data of ligaments and muscles with its editing API.

Main entry points: ``geometry.anatomy.load_default_anatomy`` and
``geometry.attachments.load_attachments`` (see docs/design.md)."""
