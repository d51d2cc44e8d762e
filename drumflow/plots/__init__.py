"""drumflow.plots"""
