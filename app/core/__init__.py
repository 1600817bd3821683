"""Settings and the database: what every part of the studio shares."""
