"""drumflow.closure"""
