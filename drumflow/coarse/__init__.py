"""drumflow.coarse"""
