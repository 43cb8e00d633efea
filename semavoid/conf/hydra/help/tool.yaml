# --help of the single-purpose commands (semavoid-export, semavoid-paper-table, semavoid-footage): what the command
# does, then every option with its default. Each command sets hydra.help.app_name and hydra.help.header.
app_name: ${hydra.job.name}
header: ${hydra.help.app_name}
footer: |
  Options are key=value (a list: 'key=[a,b]'); a typo fails with the key named. Hydra's own flags: --hydra-help.
template: |
  ${hydra.help.header}
  == Options (semavoid/conf/${hydra.job.config_name}.yaml) ==
  $CONFIG
  ${hydra.help.footer}
