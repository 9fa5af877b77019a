"""capslight.training"""
