"""What a person looks at: matplotlib figures, the HTML report, and the Meshcat scene."""
