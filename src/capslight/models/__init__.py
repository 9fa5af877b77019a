"""capslight.models"""
