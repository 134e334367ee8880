"""What a search returns and saves: one take's result, several takes' result, restart
histories.
"""
