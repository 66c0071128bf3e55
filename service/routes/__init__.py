"""The HTTP routes, one APIRouter per concern: health (and presets), jobs, events, figures,
and the web page (web)."""
