"""The study server: studies, participants and their live training sessions."""
