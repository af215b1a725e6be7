"""stage1"""
