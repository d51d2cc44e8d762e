"""drumflow.sim"""
