"""Plant identification (Section 4): ARX fits chosen by BIC, continuous all-pole fits."""
