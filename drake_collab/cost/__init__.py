"""The placement cost φ(θ): its terms, their breakdown, and sums over several takes."""
