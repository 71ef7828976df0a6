"""Scenario files shipped with sdreapf (data; listed by ``sdreapf list``)."""
