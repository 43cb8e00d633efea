"""The paper's tables (:mod:`.tables`) and ``semavoid-paper-table``'s report beside them (:mod:`.report`)."""
