"""capslight.evaluation"""
