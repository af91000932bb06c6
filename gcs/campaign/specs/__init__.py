"""The campaigns shipped with the package (``auv-campaign run NAME``)."""
