"""The application's message types and key space, shared by aiip, dacle, uav_sim and deploy.

One module per producer (``uav``, ``aiip``, ``dacle``); ``keys`` names every slot.
"""
