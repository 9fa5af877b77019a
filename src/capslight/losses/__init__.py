"""capslight.losses"""
