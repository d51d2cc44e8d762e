"""drumflow.io"""
