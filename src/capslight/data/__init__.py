"""capslight.data"""
