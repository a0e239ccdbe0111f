"""The digital twin (issue 17): identify the bench's physics from its recordings, tune a drive
on the identified model, and run design studies over physics and drive parameters.

Everything here works on recorded files and on `labrig.simulation`; nothing drives hardware
except `tune --confirm`, which runs on the rig like any `labrig run`.
"""
