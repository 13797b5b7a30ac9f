"""Gain files: certified gain sets (:mod:`~vfcert.certify.files.gainset`), their formats
(:mod:`~vfcert.certify.files.formats`) and bare files of a user's own gains (:mod:`~vfcert.certify.files.bare`).
"""
