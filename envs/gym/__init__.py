"""Gymnasium envs as the curious agent's worlds (``--env gym:<ID>``)."""
