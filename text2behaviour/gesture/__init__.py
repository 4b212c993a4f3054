"""gesture"""
