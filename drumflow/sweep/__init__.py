"""drumflow.sweep"""
