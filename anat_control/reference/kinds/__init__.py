"""The reference kinds, one module each; :mod:`anat_control.reference.registry` lists them."""
