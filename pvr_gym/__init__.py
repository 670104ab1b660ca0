"""pvr_gym: frozen pre-trained visual representations for visuo-motor learning."""
