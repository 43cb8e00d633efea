"""The ``hpatches`` benchmark (:mod:`.benchmark`): MMA and MHA (:mod:`.metrics`) on the HPatches sequences
(:mod:`.sequences`) or on a download-free set written under random homographies (:mod:`.synthetic`)."""
