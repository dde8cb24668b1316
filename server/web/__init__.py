"""HTML pages of the evaluation server: leaderboards, plots, submission pages and forms."""
